"""Commands that work against lab data (compare, calibrate, sweep, diagnose...)."""


def add_commands(sub, common):
    pass
