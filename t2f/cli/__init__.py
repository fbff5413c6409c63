"""Command-line entry points, one module per verb (t2f-data, t2f-train, t2f-eval, t2f-bench,
t2f-retarget).  What every command shares is in capture.cliutil; what the generator commands
share is in t2f.cli.args."""
