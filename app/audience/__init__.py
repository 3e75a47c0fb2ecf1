"""The audience view: the live performance in any browser (docs/audience.md).

:class:`~animesh.app.audience.publish.Audience` starts the server (app.audience.server) and
publishes each frame; the page and its vendored three.js are in ``static/``."""
