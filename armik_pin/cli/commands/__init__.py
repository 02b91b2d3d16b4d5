"""The subcommands of ``armik-pin``, one module each.

Each module defines ``NAME`` (the subcommand), ``add(subparsers)`` (its
options) and ``run(args) -> int`` (the command; its exit status); they are
registered in :data:`armik_pin.cli.main.COMMANDS`, in the order of the help.

- :mod:`~armik_pin.cli.commands.urdf`: a human arm URDF scaled to a subject;
- :mod:`~armik_pin.cli.commands.simulate`: a simulated recording of a task;
- :mod:`~armik_pin.cli.commands.estimate`: joint angles of a recording (CSV, NPZ, .mot/.sto, TRC);
- :mod:`~armik_pin.cli.commands.import_c3d`: optical motion capture → recording, URDF and setup;
- :mod:`~armik_pin.cli.commands.validate`: each method's errors against the reference, with the bounds;
- :mod:`~armik_pin.cli.commands.calibrate`: a calibrated setup from a session;
- :mod:`~armik_pin.cli.commands.view`: the meshcat viewer (served on loopback, or static HTML);
- :mod:`~armik_pin.cli.commands.plot`: Fig. 3-style figures of several methods;
- :mod:`~armik_pin.cli.commands.observability`: Cramér–Rao maps of a set-up;
- :mod:`~armik_pin.cli.commands.demo`: the end-to-end demo.
"""
