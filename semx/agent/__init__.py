"""semx.agent."""
