"""One module per `grounded` subcommand, each with `register(subparsers)`."""
