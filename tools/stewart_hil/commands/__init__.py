"""The `stewart-hil` subcommands, one module each: its parser (`register`) and its run."""
