import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def world():
    from capillab.simulators.world import PullOffWorld

    return PullOffWorld()


def cli_env():
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    return env
