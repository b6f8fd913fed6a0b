"""MCAP logs: the layout (topics, schemas, records), the writer, the logger process,
the reader, and the files as a python-can log format.

The daemon's loop never encodes or writes: it hands records to the logger
process (:mod:`omr_rt.logs.logger`), which writes them with
:class:`~omr_rt.logs.writer.LogWriter`. :class:`~omr_rt.logs.reader.McapLog`
reads any omr-rt file, finished or cut short by a crash.
"""
