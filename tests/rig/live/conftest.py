"""Rerun is imported here as the dashboard imports it (rig.live.sinks.import_rerun: with
Rust's log off unless RUST_LOG is set), before any test module imports it: the tests see
on stderr what a user of ``rig`` sees."""

from rig.live.sinks import import_rerun

import_rerun()
