"""CAN: the CANSimple codec, frame records, the DBC, the bus budget and the buses.

``cansimple`` is pure bytes <-> values (after moteus' ``multiplex.py``);
python-can appears only in ``frames`` (records <-> messages), ``bus``
(opening any python-can interface) and ``localcan`` (a python-can interface of
our own for kernels without SocketCAN).
"""
