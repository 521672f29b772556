"""A bare Zenoh router on the endpoint given, for the fault suite (a router that is not the runner)."""
import json
import sys
import time

import zenoh

config = zenoh.Config()
config.insert_json5("mode", '"router"')
config.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
config.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(config):
    print("up", flush=True)
    time.sleep(3600)
