"""Child process for the kill test: ``python tlog_writer_child.py PATH``.

Writes one HEARTBEAT record every 5 ms through a TlogWriter (timestamp = the time of the
write) and prints ``started`` after the first one, until it is killed.
"""

import sys
import time

from dcs_gcs.link.connection import mavlink
from dcs_gcs.link.tlog import TlogWriter

mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
writer = TlogWriter(sys.argv[1], flush_interval=0.5)
msg = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
first = True
while True:
    writer.write(msg.pack(mav))
    if first:
        print("started", flush=True)
        first = False
    time.sleep(0.005)
