"""What the command must offer, written out by hand (independent of the parser): tests/cli and tests/docs
check the parser and the generated reference against it."""

#: The commands, in the order ``quavmj --help`` lists them.
SUBCOMMANDS = ("run", "render", "view", "reproduce", "sweep", "bench", "compare", "study", "cache", "export",
               "scenario")
#: The options of ``quavmj run`` that docs/run-directory.md documents.
RUN_OPTIONS = ("--out", "--trigger", "--observer", "--init", "--duration", "--seed", "--record", "--strict", "--set",
               "--force", "--video", "--quiet", "--mcap")
