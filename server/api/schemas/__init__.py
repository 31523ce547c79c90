"""Request and response bodies of the REST API, one module per module of
:mod:`server.api.routes` that has any (``schemas.robot`` for ``routes.robot``, ...), and what
they share in :mod:`server.api.schemas.common`: the strict request base
(:class:`~server.api.schemas.common.RequestModel`) and the page of a paged list
(:class:`~server.api.schemas.common.Page`).

Schemas are plain pydantic models: they import nothing from :mod:`server.services`.
"""
