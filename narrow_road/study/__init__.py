"""The web study: people play the grid game against the toolkit's agents in a browser.

``app`` (the Starlette app: pages, game API, admin view), ``referee`` (the server holds each game and
advances it with the rules module), ``db`` (SQLAlchemy tables on SQLite or PostgreSQL), ``export`` (the
study's own export format, or the toolkit's dataset), ``pages`` (the HTML), ``server`` (uvicorn, one or
several workers).  ``narrow-road study serve`` / ``narrow-road study export`` are the commands.
"""
