"""The shell: argparse, text and ``--json``, exit statuses; TOML -> the settings the stages define."""

#: the BLAS libraries' own thread pools, held to one thread unless the environment says otherwise. The
#: pipeline's matrix products are small and batched: OpenBLAS's threads only spin on them (a campaign's
#: worker used 18.5 s of CPU for 8.4 s of work, 10.5 s wall instead of 9.0; a 100 Hz plan 1.77 s against
#: 1.31 s), and the commands that are parallel are so by threads or processes of their own. Set before
#: numpy is first imported (here, and so in every worker process a command spawns, which inherits it).
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def main(argv=None):
    """Run the ``tracker`` command line (see :mod:`tracker.cli.main`)."""
    import os

    for name, value in BLAS_THREADS.items():
        os.environ.setdefault(name, value)
    from tracker.cli.main import main as _main

    _main(argv)
