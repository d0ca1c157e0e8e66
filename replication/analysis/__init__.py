"""Analysis of stored results: statistics over runs (`stats`), the headline and its reports
(`report`), learning metrics and effects (`learning`), the learner study of notebook 03
(`learners`) and every figure (`plots`)."""
