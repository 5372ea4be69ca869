"""The expert's review app: a local web server for correcting flagged frames."""
