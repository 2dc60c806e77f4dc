"""Print the requirements named in pyproject.toml, one a line (used by the Dockerfile).

``python requirements.py pyproject.toml`` prints [project].dependencies; with ``--build`` it
prints [build-system].requires; ``--extra NAME`` adds that optional-dependency group (the
image carries ``dask``: ``distributed``, so the service can use a Dask cluster). Only these
lines make the cached dependency layer's key, so a change elsewhere in pyproject.toml (version,
tool settings) does not reinstall the dependencies.
"""

import sys
import tomllib

args = sys.argv[1:]
build = "--build" in args
extras = [args[i + 1] for i, a in enumerate(args) if a == "--extra"]
path = next(a for i, a in enumerate(args) if not a.startswith("--") and (i == 0 or args[i - 1] != "--extra"))
with open(path, "rb") as f:
    meta = tomllib.load(f)
if build:
    reqs = list(meta["build-system"]["requires"])
else:
    reqs = list(meta["project"].get("dependencies", []))
    for extra in extras:
        reqs += meta["project"]["optional-dependencies"][extra]
print("\n".join(reqs))
