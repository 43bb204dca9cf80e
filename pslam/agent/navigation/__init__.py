"""Navigation on the agent's own map: grid planning, path following and frontier exploration."""
