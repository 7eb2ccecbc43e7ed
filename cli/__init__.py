"""Command-line front-ends of ``main.py`` (argparse, tqdm, exit codes), a peer of ``app/``.

Every subcommand reports bad input as one line on stderr and exit status 2.
"""
