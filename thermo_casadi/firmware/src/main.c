/* AT89C2051 entry point: the main loop never blocks on a peripheral. */
#include "mcu.h"
#include "board.h"

/* sdcc needs the interrupt functions declared where main() is */
ISR(timer0_isr, 1);
ISR(uart_isr, 4);

void main(void)
{
    board_init();
    for (;;)
        board_poll();
}
