"""Writes the corpus of malformed policies the bad-input tests refuse (run from this
folder: python3 make.py). Each file is one case a probe of rally's inputs found; its
name says what is wrong with it. (Malformed ProMPs, configs, tracks and demonstrations
are made by the tests from the shipped files: a ProMP is half a megabyte.)"""

import json
import random

random.seed(1)
FEATURES, STATE, ACTIONS = 10, 12, 14


def matrix(rows, cols, value=None):
    data = [value if value is not None else random.uniform(-1, 1) for _ in range(rows * cols)]
    return [data, rows, cols]


def vector(n, value=None):
    return [[value if value is not None else random.uniform(-1, 1) for _ in range(n)], n, None]


def policy(projection_rows=FEATURES, phases=FEATURES, weight_rows=FEATURES, weight_cols=ACTIONS):
    return {
        "features": {
            "RandomFourier": {
                "weights": matrix(projection_rows, STATE),
                "phases": vector(phases),
                "bandwidth": 1.0,
            }
        },
        "weights": matrix(weight_rows, weight_cols, 0.0),
        "log_sigma": vector(ACTIONS, -1.6),
        "min_log_sigma": None,
        "max_log_sigma": None,
    }


def write(name, value):
    with open(name, "w") as f:
        json.dump(value, f)


write("policy-good.json", policy())
write("policy-13-weight-columns-for-14-sigma.json", policy(weight_cols=13))
write("policy-15-weight-columns-for-14-sigma.json", policy(weight_cols=15))
write("policy-5-weight-rows-for-10-features.json", policy(weight_rows=5))
write("policy-projection-5-rows-for-10-phases.json", policy(projection_rows=5))
huge = policy()
huge["features"]["RandomFourier"]["weights"][0][3] = 1e308
write("policy-projection-1e308.json", huge)
short = policy()
short["weights"][0] = short["weights"][0][:10]
write("policy-weights-shorter-than-their-shape.json", short)
unknown = policy()
unknown["temperature"] = 1.0
write("policy-unknown-field.json", unknown)
empty = policy(projection_rows=0, phases=0, weight_rows=0)
write("policy-0-features.json", empty)
