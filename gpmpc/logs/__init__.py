"""MCAP logging: every pipeline stage writes and reads its data through this package.

Files use JSON messages with inferred JSON schemas, so they open in Foxglove.
"""

from gpmpc.logs.reader import LogData, read_log
from gpmpc.logs.schema import LogSchemaError
from gpmpc.logs.writer import LogWriter

__all__ = ["LogData", "LogSchemaError", "LogWriter", "read_log"]
