"""The browser lab (`lab serve`): the only part of the project that imports viser.

- server.py     LabServer and serve(): the viser server, one TabApp per browser tab
- gui.py        TabApp: a tab's controls, 3D view, plots and analysis, wired to its Session
- session.py    Session: a tab's lesson, lock and real-time simulation thread (no viser)
- robot_view.py the URDF robot, its ghost at q_d, the end-effector trail, the target gizmo
- plots.py      data for the uPlot charts, the root locus, the Routh and theory tables
- probe.py      a websocket client that viser takes for a browser tab (tests, benchmark)
"""
