"""`antleg log FILE.mcap`: what a flight log says about its run.

    antleg log run.mcap                                  # duration, boards, ticks, skew, clamps, faults, end
    antleg log run.mcap --json                           # the same as one JSON object
    antleg log run.mcap --csv /boards/leg/telemetry      # one topic as CSV on stdout
    antleg log run.mcap --topics                         # the topics and how many messages each

A log that was cut short (a crash, a full disk) is read up to its last complete chunk, and the
summary says so. A file that is not a flight log: one line, exit 2. Text from the log (names,
messages, topics) is printed with control characters escaped (`\x1b`, `\n`), so a log cannot
clear the screen or set a window title.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter

from app.commands._output import dumps, tidy
from app.commands.errors import UsageError
from app.flightlog.reader import read_log
from app.flightlog.robot import LogError
from app.flightlog.summary import csv_rows, summarise
from app.textfile import shown

USES_LEG = False


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The log and how to show it."""
    parser.add_argument(
        "file", metavar="FILE.mcap", help="a flight log (--log FILE.mcap of play, serve, hexapod)"
    )
    show = parser.add_mutually_exclusive_group()
    show.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    show.add_argument("--csv", metavar="TOPIC", help="print one topic as CSV, e.g. /boards/leg/telemetry")
    show.add_argument("--topics", action="store_true", help="list the topics and their message counts")


def run(args: argparse.Namespace) -> int:
    """Read the log and print what was asked."""
    try:
        log = read_log(args.file)
    except LogError as exc:
        raise UsageError(str(exc)) from None
    if args.topics:
        counts = Counter(m.topic for m in log.messages)
        width = max((len(shown(t)) for t in counts), default=0)
        for topic in log.topics:
            print(f"{shown(topic):<{width}}  {counts[topic]}")
        return 0
    if args.csv is not None:
        try:
            rows = csv_rows(log, args.csv)
            header = next(rows)
        except KeyError:
            known = ", ".join(log.topics[:12]) or "none"
            raise UsageError(
                f"{shown(args.csv)}: no such topic in {shown(args.file)} (topics: {known})"
            ) from None
        out = csv.writer(sys.stdout, lineterminator="\n")
        out.writerow([shown(cell) for cell in header])
        out.writerows([shown(cell) for cell in row] for row in rows)
        return 0
    summary = summarise(log)
    if args.json:
        print(dumps(tidy(summary.to_dict())))
    else:
        for line in summary.lines():
            print(shown(line))  # a log's text may hold escape sequences: never sent to the terminal raw
    return 0
