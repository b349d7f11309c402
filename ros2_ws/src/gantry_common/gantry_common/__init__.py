"""Names, message layouts, QoS, parameters and the node main() that every gantry package shares."""
