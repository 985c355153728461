"""The exit codes of every command of the bench, in one place (README "The commands" documents them).

Standard library only: the command lines import it before they parse their arguments.
"""

EXIT_OK = 0  #: done, or stopped on purpose (Ctrl-C, SIGTERM, ``--duration``)
EXIT_FAILED = 1  #: the run ended but failed: a shift of the whole drive did not complete, a report failed
#: bad usage or input: a flag, a file, an unavailable bus, a peer on another DBC (contract id), another bench on
#: the same bus (cross-talk; in lockstep any second sender, an intruder included: its frames cannot be told apart)
EXIT_USAGE = 2
EXIT_PEER = 3  #: the peer never came, went silent or restarted: the run timed out waiting for it
