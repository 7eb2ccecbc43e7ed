"""Command-line front-ends of ``main.py`` (argparse, tqdm, exit codes), a peer of ``app/``.

Every subcommand reports bad input as one line on stderr and exit status 2. Building the
parser imports no torch, Qt or VTK (`cli.arguments`: one-line errors, flags added once
their subcommand is chosen, the shared ``--seed`` check); each command imports its heavy
modules after checking its input.
"""
