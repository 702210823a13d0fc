"""The bundled actor clips (demo_actor.h5: wave, handshake, punch from the synthetic test
split, with their subjects' skeletons), streamed by `reactor demo` and `reactor bench loop`."""

from pathlib import Path

DEMO_CLIP = Path(__file__).resolve().parent / "demo_actor.h5"
DEMO_KEYS = ["S001C001P005R143A023", "S001C001P005R019A058", "S001C001P005R121A050"]
