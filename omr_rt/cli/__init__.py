"""The ``omr-rt`` command: one module per subcommand, after cantools' subparsers."""
