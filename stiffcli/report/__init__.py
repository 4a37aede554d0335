"""Renderers: the files, pictures and terminal text of every command, from the application's
typed results. Nothing here estimates; ``stiffcli.analysis`` has the numbers."""
