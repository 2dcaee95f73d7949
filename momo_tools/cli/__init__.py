"""The thin `momo` command line: options, help, and the one place errors and log lines reach stderr."""
