"""One module per ``wheelchair-ppr`` subcommand (``NAME``, ``HELP``, ``add_arguments``, ``run``),
and what several of them share (:mod:`~wheelchair_ppr.commands.common`)."""
