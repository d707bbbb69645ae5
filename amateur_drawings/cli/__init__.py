"""The ``amateur-drawings`` console script: one subcommand per job."""
