"""``python -m testbed``: the signal handlers first, so that a signal during the imports of the
command line is an interrupt like any other (exit 130), then the command line."""

from testbed.signals import install_interrupt_handlers

install_interrupt_handlers()
try:
    from testbed.cli import main
except KeyboardInterrupt:  # delivered once the import was done (testbed.signals)
    import sys

    print("testbed: interrupted", file=sys.stderr)
    sys.exit(130)
else:
    import sys

    sys.exit(main())
