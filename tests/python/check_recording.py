"""Reads a macrpo recording with the `mcap` package and rebuilds every /scene message as the
`foxglove-sdk` classes of foxglove.SceneUpdate (whose constructors reject unknown fields and
wrong types), then encodes it with Foxglove's own schema. Prints one JSON summary line.

    .venv/bin/python tests/python/check_recording.py FILE.mcap
"""

import json
import sys
from typing import Any

import foxglove.messages as fm
from mcap.reader import make_reader

# Field name -> class of the nested message (lists hold that class).
NESTED: dict[str, type[Any]] = {
    "deletions": fm.SceneEntityDeletion, "entities": fm.SceneEntity, "timestamp": fm.Timestamp,
    "lifetime": fm.Duration, "metadata": fm.KeyValuePair, "cubes": fm.CubePrimitive,
    "spheres": fm.SpherePrimitive, "lines": fm.LinePrimitive, "texts": fm.TextPrimitive,
    "pose": fm.Pose, "position": fm.Vector3, "orientation": fm.Quaternion, "size": fm.Vector3,
    "color": fm.Color, "colors": fm.Color, "points": fm.Point3,
}
# foxglove's enums (pyo3 classes whose members convert with int()).
ENUMS: dict[tuple[str, str], type[Any]] = {
    ("SceneEntityDeletion", "type"): fm.SceneEntityDeletionType,
    ("LinePrimitive", "type"): fm.LinePrimitiveLineType,
}
EMPTY_OK = {"arrows", "cylinders", "triangles", "models", "indices"}


def build(cls: type[Any], data: dict[str, Any]) -> Any:
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if (cls.__name__, key) in ENUMS:
            enum = ENUMS[(cls.__name__, key)]
            kwargs[key] = next(m for m in vars(enum).values() if isinstance(m, enum) and int(m) == value)
        elif key in NESTED:
            sub = NESTED[key]
            kwargs[key] = [build(sub, v) for v in value] if isinstance(value, list) else build(sub, value)
        elif key in EMPTY_OK:
            assert value == [], f"{cls.__name__}.{key} is expected empty, got {value!r}"
        else:
            kwargs[key] = value
    return cls(**kwargs)  # raises TypeError on a field foxglove.SceneUpdate does not have


def main(path: str) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, "the recording has no summary"
        schemas = sorted({(s.name, s.encoding) for s in summary.schemas.values()})
        message_counts = summary.statistics.channel_message_counts
        counts = {c.topic: message_counts.get(c.id, 0) for c in summary.channels.values()}
        last: dict[str, int] = {}
        scenes, agent_msgs, entities = 0, 0, 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None, f"{channel.topic}: no schema"
            assert message.log_time >= last.get(channel.topic, 0), f"{channel.topic}: time went back"
            last[channel.topic] = message.log_time
            data = json.loads(message.data)
            if schema.name == "foxglove.SceneUpdate":
                update = build(fm.SceneUpdate, data)
                assert len(update.encode()) > 0
                scenes += 1
                entities += len(data["entities"])
            else:
                for key in ("observation", "action", "reward", "value", "terminated", "truncated"):
                    assert key in data, f"{channel.topic}: no `{key}`"
                agent_msgs += 1
    print(json.dumps({"schemas": schemas, "counts": counts, "scenes": scenes, "agent_messages": agent_msgs,
                      "entities": entities}))


if __name__ == "__main__":
    main(sys.argv[1])
