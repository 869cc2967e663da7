"""Pure domain types: the hand, the forearm, the mapping, protocols and subjects."""
