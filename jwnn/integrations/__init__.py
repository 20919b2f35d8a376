"""jwnn inside other toolkits: :mod:`jwnn.integrations.got10k` (the GOT-10k toolkit's API)."""
