"""A command for the CLI tests whose work makes numpy warn, as real input sometimes does."""
import numpy as np


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    print(float(np.log(np.float64(-1.0))))
    return 0
