"""Counts the messages an independent streaming reader (PyPI `mcap`, NonSeekingReader with
CRC validation) gets out of a possibly truncated MCAP before it stops.

usage: stream_count.py FILE.mcap  -> prints {"messages": N, "complete": bool}"""

import json
import sys

from mcap.stream_reader import StreamReader
from mcap.records import Message, Footer

messages = 0
complete = False
with open(sys.argv[1], "rb") as f:
    try:
        for record in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
            if isinstance(record, Message):
                messages += 1
            elif isinstance(record, Footer):
                complete = True
    except Exception as e:  # the truncated tail
        print(f"stopped: {type(e).__name__}: {e}", file=sys.stderr)
print(json.dumps({"messages": messages, "complete": complete}))
