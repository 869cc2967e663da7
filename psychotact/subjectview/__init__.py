"""The subject's own screen of a running session: model, publisher, client, app."""
