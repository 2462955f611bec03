"""report.html, the page of a counted flight: its pictures (``assets``) and the page (``page``)."""
