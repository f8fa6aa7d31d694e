"""Reading and writing gyro data: RBRLG records (interval times and angle increments) in
CSV, .npy and .npz (:mod:`rbrlg.io.records`), rate logs of any gyro (:mod:`rbrlg.io.logs`), on one CSV layer that reads the numbers
with pandas and names the line of every problem (:mod:`rbrlg.io.text`)."""

from .logs import Dropout, LogError, RateLog, load_log
from .records import (ANGLE_UNITS, TIME_UNITS, Record, RecordError, _is_frame, load_record, record_columns,
                      save_record)

__all__ = ["RateLog", "Dropout", "LogError", "load_log", "Record", "RecordError", "load_record", "save_record", "record_columns", "ANGLE_UNITS", "TIME_UNITS"]
