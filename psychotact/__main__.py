from psychotact.cli import entry

entry()
