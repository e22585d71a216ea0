# Clock -> all (latched): the resolved scenario of the run, as the launcher wrote it.

uint8[8] mac             # HMAC-SHA256 (run key), truncated: over the serialized fields after it
string yaml              # the scenario YAML text
