"""The inspector's view: the 3D scene, the panels, one page (session), the server, replays and
exports."""
