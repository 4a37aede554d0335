"""The application: one module per command, each a library function that returns a typed result.

``estimate``, ``compare``, ``inspect``, ``simulate`` and ``train`` do the work of the commands of
the same names; they read and compute but neither print nor write reports (``stiffcli.report``
renders their results, ``stiffcli.cli`` parses the command line and calls both)."""
