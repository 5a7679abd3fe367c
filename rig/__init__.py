"""The host: protocols, the session and trial engine, records, the dashboard, the report."""
