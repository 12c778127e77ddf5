"""The floor every other layer stands on: units, errors, PSDs, column names, atomic
files, the number formatter, the Jinja environment and the version. It imports nothing
else of the package."""
