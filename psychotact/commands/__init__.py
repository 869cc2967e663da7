"""One module per subcommand; see ``psychotact.cli`` for the contract."""
