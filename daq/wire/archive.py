"""How a run is laid out in an MCAP archive: the contract between recorder and analysis.

* one MCAP channel per zenoh key, ``topic`` = the key expression the message arrived on;
* messages with a codec (:func:`daq.wire.codec_for_key`): ``message_encoding = "cdr"``, a
  ``ros2msg`` schema named like the codec (``valvebench_msgs/msg/BenchSample``), payload bytes
  stored exactly as they arrived; ``log_time`` = recorder receive time (ns since the epoch),
  ``publish_time`` = the message's own host time where it has one, else the receive time;
* JSON payloads (run descriptors, live metrics): ``message_encoding = "json"``, schema
  encoding ``jsonschema`` with the schema below;
* metadata record :data:`RUN_METADATA` (string → string): the run descriptor's fields, with
  nested values JSON-encoded; attachments for whole parameter files (:data:`ATTACHMENTS`).
"""

from __future__ import annotations

RUN_METADATA = "valvebench.run"
RECORDER_METADATA = "valvebench.recorder"  # recorder version, host, split index, started
ATTACHMENTS = ("bench_params.toml", "bench_config.toml", "tuning.toml", "profile.toml",
               "friction.toml")
JSON_ENCODING = "json"
JSON_SCHEMA_ENCODING = "jsonschema"
JSON_SCHEMA = b'{"type": "object"}'
