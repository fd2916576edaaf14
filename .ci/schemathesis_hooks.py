"""Schemathesis hooks for the ibps robot API: keep generated sessions small.

Every setting the fuzzer draws for a new session is replaced by a small one, so that each
request costs milliseconds and the run stays within its time budget; everything else (names,
environments, seeds, unknown keys, wrong types) is left as generated.
"""

import schemathesis

SMALL = {"particles": 20, "thin": 1, "restarts": 1, "k_max": 2, "samples": 1, "horizon": 5}


@schemathesis.hook("map_body").apply_to(method="POST", path="/api/sessions")
def small_sessions(ctx, body):
    if isinstance(body, dict) and isinstance(body.get("settings"), dict):
        settings = body["settings"]
        for key, value in SMALL.items():
            if isinstance(settings.get(key), int) and not isinstance(settings.get(key), bool):
                settings[key] = min(settings[key], value) if settings[key] >= 1 else settings[key]
            else:
                settings.setdefault(key, value)
    elif isinstance(body, dict) and "settings" not in body:
        body["settings"] = dict(SMALL)
    return body
