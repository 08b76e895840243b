"""Keep the tests' compiled-code cache out of the user's home directory, and every ROS 2
node the tests start on this machine's loopback; property-based tests draw the same
examples every run unless told to explore."""

from __future__ import annotations

import os
import random
import tempfile

os.environ.setdefault("HYBRIDKIT_CACHE_DIR", tempfile.mkdtemp(prefix="hybridkit-test-cache-"))

# ROS 2's default discovery multicasts to the whole network: before any rclpy import (in
# this process or a child), discovery is kept to this host and each test process gets a
# domain of its own, so that two workers (or two runs on one machine) never meet
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))

# Property-based tests draw the same examples every run, so that a red run (CI's above
# all) is the change's; HYPOTHESIS_PROFILE=explore draws new ones each run, which finds
# what fixed ones miss (it found a state where the compiled and numpy predictions part by
# more than rounding), printed with what reproduces it
from hypothesis import settings

settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))
