"""The experiment: the trial loop (``trial``), its scores and statuses (``metrics``), the campaign statistics
(``statistics``) and the Rerun recording that observes a trial without steering it (``record``)."""
